# VSGM (agents/configs/vsgm.yaml) at the faster training setting of issue 35 item 2: batch 32 by
# length (pools of 50 batches sorted by length) instead of batch 4 random, the learning rate scaled by
# the square root of the batch ratio (Adam's rule, Malladi et al. 2022, "On the SDEs and Scaling
# Rules for Adaptive Gradient Algorithms": 0.001 x sqrt(32 / 4) ~ 0.003). Everything else is vsgm.yaml's.
agent: vsgm
policy: {arch: moca, graphs: [prior, current, global, map]}
epochs: 20
batch_size: 32
batching: length
lr: 0.003
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
