# Multimodal tracking, self-supervised (SPEC §4, paper Fig. 7). SG vs LSG
# instead of ANN vs SNN. The option names below are passed to the runner as
# RunSpec.task_options; the tracking issue (7) owns them.
name: tracking
nets: [sg, lsg]
options:
  train_signals: 512      # Table 1: dataset size 512 train
  val_signals: 512        # Table 1: 512 valid
  samples: 2000           # Table 1: sample length 2000 (20 s at dt 0.01, SPEC §4)
  batch_size: 32          # Table 1: batch size 32
  learning_rate: 1.0e-3   # Table 1: learning rate 1e-03
