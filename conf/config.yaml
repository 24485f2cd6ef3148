# torchrl-sketch training config: `python -m torchrl_sketch.train group=option key=value ...`
defaults:
  - env: craft
  - agent: modular
  - loss: a2c
  - optim: rmsprop
  - curriculum: default
  - collector: default
  - eval: default
  - logger: wandb
  - recipe: fast        # fast (improved, bounded to 30 min) | faithful (the paper as published)
  - _self_

seed: 0
threads: null       # torch intra-op threads (null: torch's default, one per core)
checkpoint:
  every: 100        # updates between checkpoints (0: none)
  resume: null      # path of a checkpoint.pt to resume from (the same run, continued exactly)
  init: null        # path of a checkpoint.pt to warm-start from: its policy and the critic of
                    # the tasks both runs have; optimizer, curriculum and counters start fresh
  init_fresh_stop: false  # with init: keep this run's initial STOP heads (agent.stop_bias), so a
                          # stage after one where every task ended at its goal explores STOPs again

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
