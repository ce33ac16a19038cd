# Isaac Gym Cartpole, batched in torch (SPEC §4).
name: cartpole
nets: [ann, snn, popsan]
options: {}
