"""The ROS 2 nodes of hums_mmae, one Node subclass per module (mmae_node, ground_station_node), and
what they need that is not the method: input alignment (align), the node parameters (mmae_params),
the ground-station store, the probabilities CDR encoder."""
