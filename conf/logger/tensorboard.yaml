defaults: [schema, _self_]
backend: tensorboard
