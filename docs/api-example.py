# The Python API in ten lines (run from the repository root); README.md's "## Python API".
import filmplan

scene = filmplan.load_scene("filmplan/data/demo.yaml")  # any filmplan.scene/1 file
p = filmplan.plan(scene)  # viewpoints -> assignment -> CBS routes -> simulated shot
print(f"coverage {p.metrics['coverage']:.3f}, collisions {p.metrics['collisions']}")
print(f"agents' cost {p.metrics['agents_total_cost']:.1f} m, drones {p.drones.shape}")
path = filmplan.write_plan(p, "out")  # out/plan.json (filmplan.plan/1)
filmplan.plot_plan(filmplan.read_plan(path), "out/plan.png")  # the paper-style picture
filmplan.animate_plan(p, "out/shot.gif")  # the shot as an animated GIF
