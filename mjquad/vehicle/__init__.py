"""The vehicle: parameters read from the compiled model, the state layout, the mixer, the analytic dynamics."""
