# Table 4 row 3: MOCA + Semantic Prior Graph.
agent: vsgm
policy: {arch: moca, graphs: [prior]}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
