defaults: [schema, _self_]
backend: csv
