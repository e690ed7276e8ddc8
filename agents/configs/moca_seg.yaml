# MOCA • (Table 2): MOCA without graphs, its frame input the oracle's segmentation (class map) and
# depth instead of the RGB backbone's features (the paper's •: agents/perception/frame_stream.py).
agent: moca
policy: {arch: moca}
features: {frame_input: seg_depth}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
