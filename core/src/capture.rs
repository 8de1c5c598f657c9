//! Depth capture and peeling math (issue 3): placeholder, filled by the simulation work.
