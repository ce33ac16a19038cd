# Gymnasium Ant-v4, batched (SPEC §4); comparison task (paper Fig. 8).
name: ant_v4
nets: [ann, snn, popsan]
options: {}
