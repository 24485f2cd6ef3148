defaults: [schema, _self_]
length_bound: false
weighting: false
