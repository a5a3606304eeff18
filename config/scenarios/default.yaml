# The main job: both systems in one ROS graph, recorded to one bag.
# Quadrotor: figure-8 with sensors and estimator in the loop (quad_figure8.yaml);
# turbine: NREL 5-MW at 13 m/s through a 20 % grid-voltage dip (turbine_lvrt.yaml).
# One wind_field node serves both. The rates are the graph's (msg_docs/README.md).
graph:
  name: default
  duration_s: 10.0
quad:
  scenario: quad_figure8.yaml
turbine:
  scenario: turbine_lvrt.yaml
nodes:
  bag_recorder: {}
  wind_field: {}
  trajectory: {}
  quad_plant: {}
  quad_sensors: {}
  quad_controller: {}
  turbine_plant: {}
  turbine_controller: {}
  grid_interface: {}
record:
  topics: auto
