defaults: [schema, _self_]
backend: none
