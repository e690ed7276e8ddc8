# ALFRED's Seq2Seq+PM (Table 2, first row); class head instead of the mask decoder.
agent: seq2seq
policy: {arch: seq2seq}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
