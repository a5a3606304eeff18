# Quadrotor alone as a ROS graph: the core figure-8 scenario (sensors + estimator in the loop),
# with the graph's rates (IMU = attitude loop = plant tick 250 Hz, position loop 125 Hz; see msg_docs/README.md).
graph:
  name: graph_quad
quad:
  scenario: quad_figure8.yaml
nodes:
  bag_recorder: {}
  trajectory: {}
  wind_field: {}
  quad_plant: {}
  quad_sensors: {}
  quad_controller: {}
record:
  topics: auto
