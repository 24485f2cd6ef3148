defaults: [schema_independent, _self_]
