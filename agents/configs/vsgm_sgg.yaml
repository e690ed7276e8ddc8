# VSGM •* (Table 2 last row, * = SGG model): all three semantic graphs and the spatial semantic map
# built from the learned SGG's instances, the paper's own setting (rgbd track, docs/SGG.md).
agent: vsgm
policy: {arch: moca, graphs: [prior, current, global, map]}
features: {perception: sgg}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
