"""Systems and diagrams: scenarios, closed-loop wiring and simulation, measurement, disturbance, visualisation."""
