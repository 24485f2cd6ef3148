backend: wandb
mode: offline            # offline by default; `wandb sync` uploads later
project: torchrl-sketch
exp_name: sketch
