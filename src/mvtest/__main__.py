from mvtest.cli import main

main()
