# sdc-guidance demo --scenario config/formation_demo.yaml
# five formation agents (one process each) + team simulator + recorder, pentagon of side 5 m
kind: formation
duration: 20.0
simulator:
  agents: 5
  seed: 1
guidance:
  mode: cuf      # reference | cuf | ih
