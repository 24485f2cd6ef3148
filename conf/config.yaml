# torchrl-sketch training config: `python -m torchrl_sketch.train group=option key=value ...`
# Every option, its type and its default: torchrl_sketch/trainer/config.py. The group files
# below only select a schema and override what differs from it.
defaults:
  - config_schema
  - env: craft
  - agent: modular
  - loss: a2c
  - optim: rmsprop
  - curriculum: default
  - collector: default
  - eval: default
  - logger: wandb
  - recipe: fast        # fast (improved, bounded to 30 min) | faithful | cliff
  - optional recipe_agent: ${agent}_${recipe}  # the recipe's settings for this agent, if any
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
