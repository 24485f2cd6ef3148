defaults: [schema, _self_]
weighting: false
