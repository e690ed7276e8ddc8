# Semantic Graph •* + SLAM (Table 2): the SGG's three semantic graphs and, in the map's place, Active
# Neural SLAM's egocentric obstacle / explored-area map from depth and pose (agents/memory/occupancy_map.py),
# the frame input the SGG's class map and depth (•); rgbd track.
agent: vsgm
policy: {arch: moca, graphs: [prior, current, global, map]}
features: {perception: sgg, frame_input: seg_depth, spatial_map: occupancy}
epochs: 20
batch_size: 4
lr: 0.001
lr_decay_epoch: 10
aux_weight: 0.2
seed: 123
threads: 1
