backend: csv
exp_name: sketch
