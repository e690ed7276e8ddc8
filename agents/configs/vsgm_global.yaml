# Table 4 row 2: MOCA + Semantic Global Graph only.
agent: vsgm
policy: {arch: moca, graphs: [global]}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
