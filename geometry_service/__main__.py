from geometry_service.main import main

main()
