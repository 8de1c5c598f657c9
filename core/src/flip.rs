//! FLIP math shared by backends (issue 3): placeholder, filled by the simulation work.
