# Semantic Graph •* (Table 2): the three semantic graphs from the learned SGG's instances, no map,
# the frame input the SGG's predicted class map and depth (•); rgbd track (* = SGG model).
agent: vsgm
policy: {arch: moca, graphs: [prior, current, global]}
features: {perception: sgg, frame_input: seg_depth}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
