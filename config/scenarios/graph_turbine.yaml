# NREL 5-MW alone as a ROS graph: the core LVRT scenario (averaged DFIG + converter + grid, 20 % dip
# at t = 2 s for 625 ms, 13 m/s steady wind) with the turbine plant, controller and grid interface nodes.
graph:
  name: graph_turbine
turbine:
  scenario: turbine_lvrt.yaml
nodes:
  bag_recorder: {}
  wind_field: {}
  turbine_plant: {}
  turbine_controller: {}
  grid_interface: {}
record:
  topics: auto
