# Ray: a local instance, or an existing cluster at `address`.
name: ray
address: ""               # "" starts a local Ray; "auto" or "ray://host:10001" joins a cluster
workers: 0                # jobs in flight; 0 = the cluster's CPUs / threads_per_worker
threads_per_worker: 1     # CPUs reserved (and torch threads) per job
jobs_per_gpu: 1           # with device=cuda each job reserves 1/jobs_per_gpu of a GPU
