# VSGM •* (Table 2 last row, as the paper ran it): the SGG's three semantic graphs and spatial semantic
# map, the frame input the SGG's predicted class map and depth (•) instead of RGB features; rgbd track.
# vsgm_sgg is its RGB variant.
agent: vsgm
policy: {arch: moca, graphs: [prior, current, global, map]}
features: {perception: sgg, frame_input: seg_depth}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
