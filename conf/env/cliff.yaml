defaults: [schema_cliff, _self_]
