"""What leaves a run for other tools: OpenSim's TRC and OpenSense files (`opensim_export`), a
whole session for OpenSense (`opensense_session`, `opensim_model`), a BIDS motion dataset
(`bids_export`).
"""
