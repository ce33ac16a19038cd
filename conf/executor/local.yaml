# A pool of worker processes on this machine (spawn start method).
name: local
workers: 0                # 0 = auto: one per core on cpu, gpus x jobs_per_gpu on cuda
threads_per_worker: 0     # 0 = cores / workers (never oversubscribe)
jobs_per_gpu: 1
