# Isaac Gym Ant on MuJoCo physics (SPEC §4). Backend options (e.g. nthread)
# are the MuJoCo issue's; they go under task.options.
name: ant
nets: [ann, snn, popsan]
options: {}
