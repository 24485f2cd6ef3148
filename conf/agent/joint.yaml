defaults: [schema_joint, _self_]
