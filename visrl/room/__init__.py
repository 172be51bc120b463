"""The room: tasks as data, the step rules, the model and Gymnasium env, the batched engine, baselines, the corridor."""
