# PopSAN baseline constants (SPEC §5, Tang et al. CoRL 2020). The PopSAN issue
# (6) owns these and adds experiment/antv4_popsan.yaml.
pop_size: 10              # SPEC §5: 10 receptive fields per observation dim
mean_range: 3.0           # SPEC §5: means evenly spaced on [-3, 3]
std: 0.3872983346207417   # SPEC §5: std sqrt(0.15)
out_pop: 10               # SPEC §5: 10 output neurons per action
ticks: 5                  # SPEC §5: T = 5
current_decay: 0.5        # SPEC §5
voltage_decay: 0.75       # SPEC §5
threshold: 0.5            # SPEC §5
encoder_threshold: 0.999  # SPEC §5: encoder spikes when the accumulator exceeds 0.999
surrogate_width: 1.0      # SPEC §5: pseudo-gradient window |v - 0.5| < 0.5, height 1
critic: [256, 256]        # SPEC §5: ANN critic (256, 256, ReLU)
