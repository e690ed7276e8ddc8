# MOCA without graphs (Table 2 MOCA; Table 4 row 1: no semantic graph).
agent: moca
policy: {arch: moca}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
