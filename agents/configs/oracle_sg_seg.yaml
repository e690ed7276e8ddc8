# Oracle Semantic Graph • (Table 2): the three semantic graphs from the oracle's perception, no map,
# the frame input the oracle's segmentation and depth (•) instead of RGB features; oracle track.
agent: vsgm
policy: {arch: moca, graphs: [prior, current, global]}
features: {frame_input: seg_depth}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
