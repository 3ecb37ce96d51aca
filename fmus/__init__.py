"""FMU export: C templates (templates/) and generated model code (robot/); built FMUs go to build/."""
