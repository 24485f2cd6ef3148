defaults: [schema_craft, _self_]
