"""The Hydra configs of ``torchrl_sketch.train``, shipped inside the package as
``torchrl_sketch.conf`` (group files only: the schemas live in ``torchrl_sketch.trainer.config``)."""
