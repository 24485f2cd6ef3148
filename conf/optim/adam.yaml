defaults: [schema, _self_]
name: adam
