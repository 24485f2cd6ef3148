defaults: [schema_modular, _self_]
