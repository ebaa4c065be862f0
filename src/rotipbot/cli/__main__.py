from rotipbot.cli import main

main()
