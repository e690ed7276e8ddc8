# MOCA (Table 2) trained and evaluated on the learned SGG's instances instead of the simulator's
# segmentation: its interaction masks are the SGG's predicted ones (rgbd track, docs/SGG.md). MOCA
# reads no scene graph, so with the same seed it trains the weights `moca` trains: only the masks differ.
agent: moca
policy: {arch: moca}
features: {perception: sgg}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
