# The quadrotor graph (graph_quad.yaml's nodes) on a fault scenario: under --lockstep it must reproduce
# `flightwind sim quad config/scenarios/quad_fault_graph.yaml` (test/test_quad_faults.py).
graph:
  name: graph_quad_faults
quad:
  scenario: quad_fault_graph.yaml
nodes:
  bag_recorder: {}
  trajectory: {}
  wind_field: {}
  quad_plant: {}
  quad_sensors: {}
  quad_controller: {}
record:
  topics: auto
