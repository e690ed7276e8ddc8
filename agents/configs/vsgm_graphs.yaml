# Table 4 row 5 (Table 2 'Semantic Graph'): all three semantic graphs, no map.
agent: vsgm
policy: {arch: moca, graphs: [prior, current, global]}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
