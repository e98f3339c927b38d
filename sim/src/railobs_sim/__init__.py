"""railobs-sim: scenarios, slip/slide controllers, sensor models and the offline simulator."""
