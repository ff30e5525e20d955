from hl_tasks.teleop.server import main

main()
