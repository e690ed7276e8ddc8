# Table 4 row 4: MOCA + prior and current graphs.
agent: vsgm
policy: {arch: moca, graphs: [prior, current]}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
