# Sweeps on a SLURM cluster through submitit: `python benchmarks/experiments.py fig3a
# --launcher slurm`, or `python -m torchrl_sketch.train -m hydra/launcher=slurm seed=0,1,2 ...`.
# Every option: SlurmQueueConf in hydra_plugins/hydra_submitit_launcher/config.py. Set the
# commented ones for your cluster (on the command line: hydra.launcher.partition=cpu).
defaults:
  - submitit_slurm

timeout_min: 1440           # per job; a job resumes its run folder's checkpoint when rerun
cpus_per_task: 1            # the experiment drivers run each job on one thread (threads=1)
mem_gb: 8
array_parallelism: 64       # jobs of one sweep running at once
# partition: cpu
# account: my_account
# qos: normal
# setup: ["source ~/venvs/torchrl-sketch/bin/activate"]   # run before each job's srun
